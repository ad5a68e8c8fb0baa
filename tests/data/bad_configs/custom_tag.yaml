# a custom tag
# expect-key: <file>
robot: !robot paper_3r
