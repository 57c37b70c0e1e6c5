name: town02-nocrash-dense
town: town02
role: test
density: dense
suite: nocrash
weathers: test
description: NoCrash dense traffic, test town, test weathers
