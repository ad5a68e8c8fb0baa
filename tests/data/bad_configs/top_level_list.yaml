# the top level is a list
# expect-key: <file>
- robot
- camera
