"""Media I/O adapters on PyAV."""
