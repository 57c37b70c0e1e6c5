name: town01-nocrash-regular
town: town01
role: train
density: regular
suite: nocrash
weathers: train
description: NoCrash regular traffic, training town (RL)
