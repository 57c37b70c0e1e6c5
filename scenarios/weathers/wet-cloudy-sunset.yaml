# CARLA WetCloudySunset (test weather): low sun behind heavy clouds, dim warm light, wet road.
name: wet-cloudy-sunset
split: test
description: low sun behind heavy clouds, dim warm light, wet road
sun_azimuth_deg: 200
sun_elevation_deg: 8
light_color: [0.92, 0.7, 0.55]
ambient: 0.58
diffuse: 0.25
specular: 0.08
brightness: 0.9
sky_zenith: [78, 78, 102]
sky_horizon: [205, 140, 110]
sun_glow: 0.35
sun_glow_color: [255, 170, 110]
clouds: 0.8
cloud_color: [120, 105, 115]
fog_density: 0.006
fog_start_m: 15
wetness: 0.75
rain: 0.0
