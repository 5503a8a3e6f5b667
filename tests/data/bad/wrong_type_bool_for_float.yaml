# expect: contact.friction
version: 1
contact:
  friction: yes
