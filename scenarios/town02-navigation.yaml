name: town02-navigation
town: town02
role: test
density: empty
suite: navigation
weathers: test
description: CoRL2017 navigation in the test town, test weathers (empty)
