"""Developer tools: profilers run by hand, never by the runtime or the tests."""
