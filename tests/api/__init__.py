"""API and service tests: real servers over HTTP and WebSocket."""
