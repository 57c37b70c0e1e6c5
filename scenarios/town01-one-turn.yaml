name: town01-one-turn
town: town01
role: train
density: empty
suite: one-turn
weathers: train
description: CoRL2017 one-turn in the training town (empty)
