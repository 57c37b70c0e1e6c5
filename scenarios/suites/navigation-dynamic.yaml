# CoRL2017 "Navigation with dynamic obstacles": the navigation routes, with traffic.
name: navigation-dynamic
routes: navigation
timeout_speed_kmh: 10
timeout_slack_s: 10
terminate_on: [off_route, stuck]
