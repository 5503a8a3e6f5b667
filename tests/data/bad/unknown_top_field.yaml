# expect: colour
version: 1
colour: blue
