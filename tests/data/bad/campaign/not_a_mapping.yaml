# expect: must be a mapping
- version: 1
- name: list
