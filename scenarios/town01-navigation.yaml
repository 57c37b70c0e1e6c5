name: town01-navigation
town: town01
role: train
density: empty
suite: navigation
weathers: train
description: CoRL2017 navigation in the training town (empty)
