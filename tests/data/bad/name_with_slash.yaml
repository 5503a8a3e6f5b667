# expect: name
version: 1
name: ../evil
