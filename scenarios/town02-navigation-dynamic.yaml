name: town02-navigation-dynamic
town: town02
role: test
density: regular
suite: navigation-dynamic
weathers: test
description: CoRL2017 navigation with dynamic obstacles, test town, test weathers
