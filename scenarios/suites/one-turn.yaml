# CoRL2017 "One turn": routes with exactly one turn at a junction.
name: one-turn
routes: one-turn
timeout_speed_kmh: 10
timeout_slack_s: 10
terminate_on: [off_route, stuck]
