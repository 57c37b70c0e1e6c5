name: town02-straight
town: town02
role: test
density: empty
suite: straight
weathers: test
description: CoRL2017 straight in the test town, test weathers (empty)
