name: town02-nocrash-regular
town: town02
role: test
density: regular
suite: nocrash
weathers: test
description: NoCrash regular traffic, test town, test weathers
