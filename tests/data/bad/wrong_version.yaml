# expect: version
version: 2
