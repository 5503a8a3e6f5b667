# expect: cut.speed_mm_per_min
version: 1
cut:
  speed_mm_per_min: .nan
