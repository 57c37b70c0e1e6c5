# CoRL2017 "Navigation": routes with two or more turns, usually in an empty town.
name: navigation
routes: navigation
timeout_speed_kmh: 10
timeout_slack_s: 10
terminate_on: [off_route, stuck]
