# CARLA SoftRainSunset (test weather): low sun, overcast, light rain, wet road, mist.
name: soft-rain-sunset
split: test
description: low sun through overcast, light rain, wet road, mist
sun_azimuth_deg: 200
sun_elevation_deg: 8
light_color: [0.88, 0.68, 0.55]
ambient: 0.62
diffuse: 0.2
specular: 0.08
brightness: 0.9
sky_zenith: [92, 90, 104]
sky_horizon: [190, 138, 118]
sun_glow: 0.2
sun_glow_color: [250, 165, 115]
clouds: 0.95
cloud_color: [130, 118, 122]
fog_density: 0.011
fog_start_m: 8
wetness: 0.85
rain: 0.45
rain_angle_deg: 8
rain_color: [200, 190, 190]
