// Swagger UI's OAuth2 redirect page (/docs/oauth2-redirect): hands the provider's answer (code and state,
// or an error) back to the Swagger UI window that opened the sign-in popup, then closes the popup.
// The logic of swagger-ui-dist's oauth2-redirect.html, as a file (the docs' CSP allows no inline script).
(() => {
  function run() {
    const oauth2 = window.opener?.swaggerUIRedirectOauth2;
    if (!oauth2) {
      document.body.textContent = 'This page finishes a sign-in started from the API docs (/docs).';
      return;
    }
    const raw = /code|token|error/.test(location.hash) ? location.hash.substring(1) : location.search.substring(1);
    const qp = Object.fromEntries(new URLSearchParams(raw));
    const isValid = qp.state === oauth2.state;
    const flow = oauth2.auth.schema.get('flow');
    if (['accessCode', 'authorizationCode', 'authorization_code'].includes(flow) && !oauth2.auth.code) {
      if (!isValid) {
        oauth2.errCb({
          authId: oauth2.auth.name,
          source: 'auth',
          level: 'warning',
          message: 'Authorization may be unsafe: the state sent was not returned by the provider.',
        });
      }
      if (qp.code) {
        delete oauth2.state;
        oauth2.auth.code = qp.code;
        oauth2.callback({ auth: oauth2.auth, redirectUrl: oauth2.redirectUrl });
      } else {
        const message = qp.error
          ? `[${qp.error}]: ${qp.error_description || 'no authorization code received from the provider.'}`
          : '[Authorization failed]: no authorization code received from the provider.';
        oauth2.errCb({ authId: oauth2.auth.name, source: 'auth', level: 'error', message });
      }
    } else {
      oauth2.callback({ auth: oauth2.auth, token: qp, isValid, redirectUrl: oauth2.redirectUrl });
    }
    window.close();
  }
  if (document.readyState !== 'loading') run();
  else document.addEventListener('DOMContentLoaded', run);
})();
