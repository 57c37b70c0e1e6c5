# NoCrash: navigation routes; any collision ends the episode; time limit (5 km/h + 20 s).
name: nocrash
routes: navigation
timeout_speed_kmh: 5
timeout_slack_s: 20
terminate_on: [collision_vehicle, collision_pedestrian, off_route, stuck]
