"""CLI verbs, one module per group. Each imports only typer at load time and its heavy modules lazily."""
