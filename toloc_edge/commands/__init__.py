"""CLI verbs, one module per group. Each imports only click at load time and its heavy modules lazily."""
