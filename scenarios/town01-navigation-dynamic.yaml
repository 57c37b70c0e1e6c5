name: town01-navigation-dynamic
town: town01
role: train
density: regular
suite: navigation-dynamic
weathers: train
description: CoRL2017 navigation with dynamic obstacles, training town
