"""TLS, tokens and safe defaults (issue 16): no token, a wrong token, a read token on a write RPC
and an admin token, over plain and TLS connections, from the Python client, cadpctl (cadp::Client)
and buf curl; mutual TLS; and the server refusing to listen beyond loopback unprotected.

The certificates are made with openssl at test time: a CA, a server certificate for localhost and
127.0.0.1, a client certificate, and a second CA that the server does not trust."""
import json
import os
import subprocess

import grpc
import pytest

from conftest import BUF, CADPCTL, ROOT, SERVER, ServerProcess
from cadp_client import CadpError, Client

ADMIN = "admin-9f8e7d6c5b4a39281706"
READ = "read-0a1b2c3d4e5f60718293"
WRONG = "wrong-00000000000000000000"


def openssl(*args, cwd):
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


def make_ca(directory, name):
    openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
            "-nodes", "-keyout", name + ".key", "-out", name + ".pem", "-days", "2",
            "-subj", "/CN=cadp test " + name,
            "-addext", "basicConstraints=critical,CA:TRUE",
            "-addext", "keyUsage=critical,keyCertSign,cRLSign", cwd=directory)


def make_cert(directory, name, ca, extensions):
    openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
            "-keyout", name + ".key", "-out", name + ".csr", "-subj", "/CN=" + name,
            cwd=directory)
    with open(os.path.join(directory, name + ".ext"), "w") as f:
        f.write(extensions)
    openssl("x509", "-req", "-in", name + ".csr", "-CA", ca + ".pem", "-CAkey", ca + ".key",
            "-CAcreateserial", "-out", name + ".pem", "-days", "2", "-extfile", name + ".ext",
            cwd=directory)


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    """Paths of the throwaway PEM files, by name: ca, server, client, other_ca, stranger."""
    d = str(tmp_path_factory.mktemp("pki"))
    make_ca(d, "ca")
    make_cert(d, "server", "ca", "subjectAltName=DNS:localhost,IP:127.0.0.1\n"
              "extendedKeyUsage=serverAuth\n")
    make_cert(d, "client", "ca", "extendedKeyUsage=clientAuth\n")
    make_ca(d, "other_ca")
    make_cert(d, "stranger", "other_ca", "extendedKeyUsage=clientAuth\n")
    with open(os.path.join(d, "tokens"), "w") as f:
        f.write("# role token\n\nadmin %s  # the operator\nread %s\n" % (ADMIN, READ))
    return {name: os.path.join(d, name) for name in
            ("ca", "server", "client", "other_ca", "stranger", "tokens")}


def tls_flags(pki):
    return ["--tls_cert=%s.pem" % pki["server"], "--tls_key=%s.key" % pki["server"]]


@pytest.fixture(scope="module", params=["plain", "tls"])
def secured(request, pki, tmp_path_factory):
    """A server with tokens, plain or over TLS: (server, the Client kwargs that reach it)."""
    flags = ["--auth_token_file=%s" % pki["tokens"], "--log_level=debug"]
    kwargs = {}
    if request.param == "tls":
        flags += tls_flags(pki)
        kwargs["ca_file"] = pki["ca"] + ".pem"
    s = ServerProcess(tmp_path_factory.mktemp("auth_" + request.param), *flags)
    yield s, kwargs
    s.terminate()


def code_of(fn):
    with pytest.raises(CadpError) as e:
        fn()
    return e.value.code


# ---- Python client ----

def test_python_no_wrong_read_and_admin_tokens(secured, monkeypatch):
    server, kwargs = secured
    monkeypatch.delenv("CADP_TOKEN", raising=False)
    with Client(server.address, **kwargs) as c:
        assert c.health() == "SERVING"  # health is open
        assert code_of(c.runs) == grpc.StatusCode.UNAUTHENTICATED
    with Client(server.address, token=WRONG, **kwargs) as c:
        assert code_of(c.runs) == grpc.StatusCode.UNAUTHENTICATED
    with Client(server.address, token=READ, **kwargs) as c:
        assert isinstance(c.runs(), list)
        assert c.scenario("matrix/penalty").spec.n_agents == 2
        with pytest.raises(CadpError) as denied:
            c.create_environments("matrix/penalty")
        assert denied.value.code == grpc.StatusCode.PERMISSION_DENIED
        assert "needs the admin role" in denied.value.details
        assert code_of(lambda: c.create_run("qmix_cadp", scenario="matrix/penalty")) == \
            grpc.StatusCode.PERMISSION_DENIED
    with Client(server.address, token=ADMIN, **kwargs) as c:
        with c.create_environments("matrix/penalty", count=2, seed=1) as envs:
            assert envs.reset().reward.shape == (2,)
        run = c.create_run("qmix_cadp", scenario="matrix/penalty", overrides={"t_max": 100})
        # A read token may watch and read what an admin made, not delete it.
        with Client(server.address, token=READ, **kwargs) as reader:
            assert reader.run(run.run_id).info()["run_id"] == run.run_id
            assert code_of(reader.run(run.run_id).delete) == grpc.StatusCode.PERMISSION_DENIED
        run.delete()
    # The server never writes a token, not even at --log_level=debug.
    log = server.log()
    assert ADMIN not in log and READ not in log and WRONG not in log


def test_python_token_from_cadp_token(secured, monkeypatch):
    server, kwargs = secured
    monkeypatch.setenv("CADP_TOKEN", READ)
    with Client(server.address, **kwargs) as c:
        assert isinstance(c.runs(), list)
        assert code_of(lambda: c.create_environments("matrix/penalty")) == \
            grpc.StatusCode.PERMISSION_DENIED
    with Client(server.address, token=ADMIN, **kwargs) as c:  # token= wins over CADP_TOKEN
        c.create_environments("matrix/penalty").close()


def test_tls_server_refuses_plain_and_untrusted_clients(pki, fresh_server):
    server = fresh_server(*tls_flags(pki))
    with Client(server.address, ca_file=pki["ca"] + ".pem", timeout=5) as c:
        assert c.runs() == []  # TLS without tokens: open on loopback
    with Client(server.address, timeout=5) as c:
        assert code_of(c.runs) == grpc.StatusCode.UNAVAILABLE
    with Client(server.address, ca_file=pki["other_ca"] + ".pem", timeout=5) as c:
        assert code_of(c.runs) == grpc.StatusCode.UNAVAILABLE  # the server's cert is not trusted


def test_mutual_tls_requires_a_client_certificate_from_the_ca(pki, fresh_server):
    server = fresh_server(*tls_flags(pki), "--tls_client_ca=%s.pem" % pki["ca"])
    ca = pki["ca"] + ".pem"
    with Client(server.address, ca_file=ca, cert_file=pki["client"] + ".pem",
                key_file=pki["client"] + ".key", timeout=5) as c:
        assert c.runs() == []
    with Client(server.address, ca_file=ca, timeout=5) as c:
        assert code_of(c.runs) == grpc.StatusCode.UNAVAILABLE
    with Client(server.address, ca_file=ca, cert_file=pki["stranger"] + ".pem",
                key_file=pki["stranger"] + ".key", timeout=5) as c:
        assert code_of(c.runs) == grpc.StatusCode.UNAVAILABLE


def test_client_rejects_half_a_key_pair(pki):
    with pytest.raises(ValueError):
        Client("127.0.0.1:1", ca_file=pki["ca"] + ".pem", cert_file=pki["client"] + ".pem")
    with pytest.raises(ValueError):
        Client("127.0.0.1:1", cert_file=pki["client"] + ".pem", key_file=pki["client"] + ".key")


# ---- cadpctl (cadp::Client) ----

def cadpctl(server, kwargs, *args, env_token=None):
    flags = ["--address", server.address, "--timeout_s", "10"]
    if "ca_file" in kwargs:
        flags += ["--tls_ca", kwargs["ca_file"]]
    env = dict(os.environ)
    env.pop("CADP_TOKEN", None)
    if env_token:
        env["CADP_TOKEN"] = env_token
    return subprocess.run([CADPCTL, *args, *flags], capture_output=True, text=True, timeout=120,
                          env=env)


def test_cadpctl_no_wrong_read_and_admin_tokens(secured):
    server, kwargs = secured
    assert cadpctl(server, kwargs, "health").returncode == 0
    none = cadpctl(server, kwargs, "runs")
    assert none.returncode == 1 and "UNAUTHENTICATED" in none.stderr, none.stderr
    wrong = cadpctl(server, kwargs, "runs", "--token", WRONG)
    assert wrong.returncode == 1 and "UNAUTHENTICATED" in wrong.stderr, wrong.stderr
    read = cadpctl(server, kwargs, "runs", "--token", READ)
    assert read.returncode == 0, read.stderr
    denied = cadpctl(server, kwargs, "env-random", "matrix/penalty", "--episodes", "1",
                     "--token", READ)
    assert denied.returncode == 1 and "PERMISSION_DENIED" in denied.stderr, denied.stderr
    admin = cadpctl(server, kwargs, "env-random", "matrix/penalty", "--episodes", "1",
                    "--token", ADMIN)
    assert admin.returncode == 0, admin.stderr
    from_env = cadpctl(server, kwargs, "env-random", "matrix/penalty", "--episodes", "1",
                       env_token=ADMIN)
    assert from_env.returncode == 0, from_env.stderr


def test_cadpctl_mutual_tls(pki, fresh_server):
    server = fresh_server(*tls_flags(pki), "--tls_client_ca=%s.pem" % pki["ca"])
    base = [CADPCTL, "runs", "--address", server.address, "--timeout_s", "5",
            "--tls_ca", pki["ca"] + ".pem"]
    ok = subprocess.run(base + ["--tls_cert", pki["client"] + ".pem",
                                "--tls_key", pki["client"] + ".key"],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    no_cert = subprocess.run(base, capture_output=True, text=True, timeout=60)
    assert no_cert.returncode == 1 and "UNAVAILABLE" in no_cert.stderr, no_cert.stderr
    missing = subprocess.run(base + ["--tls_cert", "/nonexistent.pem", "--tls_key", "/x.key"],
                             capture_output=True, text=True, timeout=60)
    assert missing.returncode == 1 and "/nonexistent.pem" in missing.stderr, missing.stderr


# ---- buf curl ----

def buf_curl(server, kwargs, method, body, *headers, schema=False, verbose=False):
    """buf curl with `headers`, which its reflection requests carry too; with `schema`, the
    protos come from protos/ instead of reflection."""
    args = [BUF, "curl", "--protocol", "grpc", "-d", json.dumps(body)]
    for h in headers:
        args += ["-H", h]
    if schema:
        args += ["--schema", os.path.join(ROOT, "protos")]
    elif headers:
        args += ["--reflect-header", "*"]
    if verbose:
        args += ["-v"]
    if "ca_file" in kwargs:
        args += ["--cacert", kwargs["ca_file"]]
        url = "https://%s/%s" % (server.address, method)
    else:
        args += ["--http2-prior-knowledge"]
        url = "http://%s/%s" % (server.address, method)
    return subprocess.run(args + [url], capture_output=True, text=True, timeout=60)


def buf_code(proc):
    assert proc.returncode != 0, proc.stdout
    return json.loads(proc.stderr[proc.stderr.index("{"):])["code"]


def test_buf_curl_no_wrong_read_and_admin_tokens(secured):
    server, kwargs = secured
    list_runs, create = "cadp.v1.TrainingService/ListRuns", \
        "cadp.v1.EnvironmentService/CreateEnvironments"
    env = {"scenario": "matrix/penalty", "count": 1}
    # Without a valid token reflection is refused too (buf then reports the service as not
    # found), so these two calls take the schema from protos/.
    assert buf_code(buf_curl(server, kwargs, list_runs, {}, schema=True)) == "unauthenticated"
    assert buf_code(buf_curl(server, kwargs, list_runs, {}, "Authorization: Bearer " + WRONG,
                             schema=True)) == "unauthenticated"
    refused = buf_curl(server, kwargs, list_runs, {}, verbose=True)
    assert refused.returncode != 0 and "Grpc-Status: 16" in refused.stderr, refused.stderr
    read = buf_curl(server, kwargs, list_runs, {}, "Authorization: Bearer " + READ)
    assert read.returncode == 0, read.stderr
    assert buf_code(buf_curl(server, kwargs, create, env,
                             "Authorization: Bearer " + READ)) == "permission_denied"
    admin = buf_curl(server, kwargs, create, env, "Authorization: Bearer " + ADMIN)
    assert admin.returncode == 0, admin.stderr
    assert len(json.loads(admin.stdout)["envIds"]) == 1


def test_buf_curl_mutual_tls(pki, fresh_server):
    server = fresh_server(*tls_flags(pki), "--tls_client_ca=%s.pem" % pki["ca"])
    url = "https://%s/grpc.health.v1.Health/Check" % server.address
    base = [BUF, "curl", "--protocol", "grpc", "--cacert", pki["ca"] + ".pem"]
    ok = subprocess.run(base + ["--cert", pki["client"] + ".pem", "--key", pki["client"] + ".key",
                                url], capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout) == {"status": "SERVING"}
    refused = subprocess.run(base + [url], capture_output=True, text=True, timeout=60)
    assert refused.returncode != 0


# ---- the server's flags and safe defaults ----

def start_server(tmp_path, *flags):
    return subprocess.run([SERVER, "--data_dir=%s" % (tmp_path / "data"), *flags],
                          capture_output=True, text=True, timeout=60)


def test_refuses_non_loopback_without_tokens_in_one_line(tmp_path):
    proc = start_server(tmp_path, "--address=0.0.0.0:0")
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "refusing to listen on 0.0.0.0:0 without tokens or mutual TLS" in lines[0]
    assert "--auth_token_file" in lines[0] and "--insecure_listen" in lines[0]
    # TLS alone authenticates nobody: still refused.
    assert start_server(tmp_path, "--address=[::]:0", "--tls_cert=x", "--tls_key=y").returncode == 1


@pytest.mark.parametrize("flag", ["--insecure_listen", "--auth_token_file"])
def test_non_loopback_with_tokens_or_insecure_listen(pki, tmp_path, flag):
    value = flag if flag == "--insecure_listen" else "%s=%s" % (flag, pki["tokens"])
    proc = subprocess.Popen([SERVER, "--address=0.0.0.0:0", "--data_dir=%s" % (tmp_path / "d2"),
                             value], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert "listening on 0.0.0.0:" in line, proc.stderr.read() if proc.poll() else line
    finally:
        proc.terminate()
        proc.wait(timeout=15)


@pytest.mark.parametrize("flags, message", [
    (["--auth_token_file=/nonexistent/tokens"], "--auth_token_file: cannot read /nonexistent"),
    (["--tls_cert=/nonexistent.pem", "--tls_key=/nonexistent.key"], "--tls_cert: cannot read"),
    (["--tls_key=/nonexistent.key"], "--tls_cert and --tls_key go together"),
    (["--tls_client_ca=/nonexistent.pem"], "--tls_client_ca needs --tls_cert and --tls_key"),
])
def test_bad_security_flags_are_named(tmp_path, flags, message):
    proc = start_server(tmp_path, "--address=127.0.0.1:0", *flags)
    assert proc.returncode == 1
    assert message in proc.stderr, proc.stderr


def test_bad_token_file_names_the_line_not_the_token(tmp_path):
    tokens = tmp_path / "tokens"
    tokens.write_text("admin %s\nowner secret-secret-secret-1\n" % ADMIN)
    proc = start_server(tmp_path, "--address=127.0.0.1:0", "--auth_token_file=%s" % tokens)
    assert proc.returncode == 1
    assert "line 2: unknown role 'owner'" in proc.stderr, proc.stderr
    assert "secret-secret" not in proc.stderr and ADMIN not in proc.stderr


def test_help_lists_the_security_flags():
    out = subprocess.run([SERVER, "--helpfull"], capture_output=True, text=True, timeout=30)
    text = out.stdout + out.stderr
    for flag in ("--tls_cert", "--tls_key", "--tls_client_ca", "--auth_token_file",
                 "--insecure_listen"):
        assert flag in text, flag
