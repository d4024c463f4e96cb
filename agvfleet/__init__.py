"""agvfleet, the application: the command line, its commands, benchmarks, launcher,
reports and developer tools. It sits above every domain package and may import any."""
