# CARLA ClearNoon: high sun, blue sky, a few clouds, light haze, dry road.
name: clear-noon
split: train
description: high sun, clear blue sky, dry road
sun_azimuth_deg: 135        # [deg] towards the sun, 0 = east, counter-clockwise
sun_elevation_deg: 65       # [deg]
light_color: [1.0, 1.0, 0.96]
ambient: 0.55
diffuse: 0.45
specular: 0.05
sky_zenith: [62, 120, 210]
sky_horizon: [185, 208, 232]
sun_glow: 0.15
clouds: 0.15
fog_density: 0.0025         # [1/m] light haze
fog_start_m: 20
wetness: 0.0
rain: 0.0
