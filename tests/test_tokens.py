"""Bearer-token files read the same way by the server and by every client command."""

import pytest

from digitact.cli import main
from digitact.service.api.auth import TOKEN_ENV, read_bearer_token
from digitact.service.api.server import ServerSetupError, read_token


def test_a_token_file_is_stripped_and_wins_over_the_environment(tmp_path, monkeypatch):
    token = tmp_path / "token"
    token.write_text("  s3cret\n")
    monkeypatch.setenv(TOKEN_ENV, "from-env")
    assert read_bearer_token(str(token)) == read_token(str(token)) == "s3cret"
    assert read_bearer_token(None) == read_token("") == "from-env"
    monkeypatch.delenv(TOKEN_ENV)
    assert read_bearer_token(None) == ""


@pytest.mark.parametrize(("content", "message"), [("\n", "is empty"), (None, "No such file")])
def test_an_empty_or_missing_token_file_is_refused_on_both_sides(tmp_path, capsys, content, message):
    token = tmp_path / "token"
    if content is not None:
        token.write_text(content)
    with pytest.raises(ServerSetupError, match=f"token_file: .*{message}"):
        read_token(str(token))
    # A client with a token file that holds nothing would be refused later as UNAUTHENTICATED; say so now.
    assert main(["health", "--server", "127.0.0.1:1", "--token-file", str(token)]) == 2
    err = capsys.readouterr().err
    assert "--token-file:" in err and message in err
