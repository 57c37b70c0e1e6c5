name: town02-one-turn
town: town02
role: test
density: empty
suite: one-turn
weathers: test
description: CoRL2017 one-turn in the test town, test weathers (empty)
