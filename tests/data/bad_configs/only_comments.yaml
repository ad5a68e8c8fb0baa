# nothing here
# expect-key: <file>
