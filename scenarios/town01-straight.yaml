name: town01-straight
town: town01
role: train
density: empty
suite: straight
weathers: train
description: CoRL2017 straight in the training town (empty)
