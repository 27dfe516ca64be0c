from nanofab_cli.cli import main

main()
