# CARLA ClearSunset: low sun, orange light and long glow on the horizon, dry road.
name: clear-sunset
split: train
description: low sun, orange light, glowing horizon, dry road
sun_azimuth_deg: 200
sun_elevation_deg: 9
light_color: [1.0, 0.72, 0.48]
ambient: 0.48
diffuse: 0.52
specular: 0.08
brightness: 1.2
sky_zenith: [55, 75, 140]
sky_horizon: [250, 165, 95]
sun_glow: 0.85
sun_glow_color: [255, 200, 120]
clouds: 0.2
cloud_color: [240, 170, 140]
fog_density: 0.003
fog_start_m: 20
wetness: 0.0
rain: 0.0
