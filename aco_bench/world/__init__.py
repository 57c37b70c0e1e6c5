"""The town world: SUMO network and traffic, ego vehicle, routes, infractions, gymnasium Env."""
