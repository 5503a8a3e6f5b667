# expect: version
name: x
