# an object tag (never constructed: safe loading)
# expect-key: <file>
name: !!python/object/apply:os.system ["echo pwned"]
