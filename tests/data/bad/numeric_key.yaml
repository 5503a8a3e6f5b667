# expect: field name
version: 1
1: 2
