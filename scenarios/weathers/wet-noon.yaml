# CARLA WetNoon: after the rain — high sun, broken clouds, wet and reflective road.
name: wet-noon
split: train
description: high sun after rain, broken clouds, wet reflective road
sun_azimuth_deg: 135
sun_elevation_deg: 60
light_color: [0.97, 0.98, 1.0]
ambient: 0.55
diffuse: 0.4
specular: 0.1
sky_zenith: [85, 125, 185]
sky_horizon: [190, 205, 222]
sun_glow: 0.1
clouds: 0.45
fog_density: 0.004
fog_start_m: 15
wetness: 0.8
rain: 0.0
