"""The .tolb bundle: schema (layout and names), contract (what a valid manifest holds), reader, graph check, summary."""
