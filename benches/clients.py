"""N bearer-token clients for a benchmark: DIR/tokens.txt (client i's token on line i, as
`tpose-load --tokens-file` reads it) and DIR/clients.toml (their SHA-256s, for the server's
`auth.tokens_file`; client i is `robot-i`).

Usage: python3 benches/clients.py DIR N
"""

import hashlib
import secrets
import sys


def main() -> None:
    out, n = sys.argv[1], int(sys.argv[2])
    tokens = [secrets.token_hex(16) for _ in range(n)]
    with open(f"{out}/tokens.txt", "w") as f:
        f.write("\n".join(tokens) + "\n")
    with open(f"{out}/clients.toml", "w") as f:
        for i, t in enumerate(tokens):
            digest = hashlib.sha256(t.encode()).hexdigest()
            f.write(f'[[clients]]\nname = "robot-{i}"\nsha256 = "{digest}"\n\n')


if __name__ == "__main__":
    main()
