# expect: UTF-8
version: 1
name: ÿþ
