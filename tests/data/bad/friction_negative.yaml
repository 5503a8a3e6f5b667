# expect: contact.friction
version: 1
contact:
  friction: -0.1
