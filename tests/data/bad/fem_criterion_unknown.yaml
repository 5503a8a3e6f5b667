# expect: damage.fem.matrix_criterion
version: 1
damage:
  fem:
    matrix_criterion: tresca
