# CARLA HardRainNoon: overcast, dark, heavy rain streaks, fog, flooded road.
name: hard-rain-noon
split: train
description: overcast and dark, heavy rain, fog, flooded road
sun_azimuth_deg: 135
sun_elevation_deg: 60
light_color: [0.82, 0.85, 0.9]
ambient: 0.72
diffuse: 0.12
specular: 0.1
brightness: 0.85
sky_zenith: [88, 92, 102]
sky_horizon: [140, 145, 152]
sun_glow: 0.0
clouds: 1.0
cloud_color: [110, 112, 120]
fog_density: 0.022
fog_start_m: 5
wetness: 1.0
rain: 1.0
rain_angle_deg: 12
rain_color: [190, 195, 205]
