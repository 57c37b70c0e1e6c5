name: town01-nocrash-dense
town: town01
role: train
density: dense
suite: nocrash
weathers: train
description: NoCrash dense traffic, training town (RL)
