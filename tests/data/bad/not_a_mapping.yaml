# expect: mapping
- version: 1
- name: x
