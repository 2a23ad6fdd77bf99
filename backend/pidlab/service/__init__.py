"""Service layer: settings, the SQLite store, sessions off the event loop, subscribers, limits."""
