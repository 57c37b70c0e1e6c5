# CoRL2017 "Straight": routes with no turn; collisions do not end the episode.
name: straight
routes: straight
timeout_speed_kmh: 10      # time limit = route length at 10 km/h ...
timeout_slack_s: 10        # ... + 10 s
terminate_on: [off_route, stuck]
