"""The herding world: simulator, monitor, scenarios, outputs."""
