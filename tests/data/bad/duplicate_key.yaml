# expect: duplicate key 'rake_deg'
version: 1
tool:
  rake_deg: 25
  rake_deg: 30
