"""A vendor-style VDA 5050 AGV for the tests, sharing no code with agvfleet's agent."""
