# broken syntax
# expect-key: <file>
robot:
  q0: [0, 1
camera:
  focal: 1
