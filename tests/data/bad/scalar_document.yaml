# expect: mapping
just some text
